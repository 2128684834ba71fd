# preset: paper (the default): the paper's settings. They are the schema's own defaults, so nothing is filled in;
# a scenario with this preset is exactly what it writes. Use it for the paper's scenarios and comparisons with it.
{}
