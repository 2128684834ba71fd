"""Read an .rrd back for tests: rows and component values per entity path."""

from collections import Counter
from pathlib import Path

import pyarrow as pa
from rerun.chunk import RrdReader


class Recording:
    """Rows and columns of one .rrd, by entity path."""

    def __init__(self, path: Path):
        reader = RrdReader(path)
        self.blueprint_strings: set[str] = set()   # every string in the default blueprint (view names, origins)
        for store in reader.blueprints():
            for chunk in reader.stream(store=store).collect().stream().to_chunks():
                batch = chunk.to_record_batch()
                for name in batch.schema.names:
                    for value in batch.column(name).to_pylist():
                        if isinstance(value, list) and value and isinstance(value[0], str):
                            self.blueprint_strings.update(value)
        self.rows: Counter = Counter()
        self.batches: dict[str, list[pa.RecordBatch]] = {}
        self.static: dict[str, list[pa.RecordBatch]] = {}
        for chunk in reader.stream().collect().stream().to_chunks():
            self.rows[(chunk.entity_path, chunk.is_static)] += chunk.num_rows
            target = self.static if chunk.is_static else self.batches
            target.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())

    def entities(self, prefix: str) -> set[str]:
        return {path for path, _ in self.rows if path.startswith(prefix)}

    def column(self, entity: str, name: str) -> list:
        """Temporal values of one component, sorted by sim_time."""
        pairs = []
        for batch in self.batches[entity]:
            if name in batch.schema.names:
                pairs += zip(batch.column("sim_time").to_pylist(), batch.column(name).to_pylist())
        return [value for _, value in sorted(pairs, key=lambda p: p[0])]

    def times_s(self, entity: str, name: str) -> list[float]:
        times = [t for b in self.batches[entity] if name in b.schema.names for t in b.column("sim_time").to_pylist()]
        return sorted(t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9 for t in times)
