# The paper's Table II grid (CoDriveVLM, Liu et al.): five fleet x request settings x dispatch methods x seeds.
#
#   codrive sweep scenarios/sweeps/paper_table2.yaml --seeds 3 -j 2      # rule-based and optimal methods
#   codrive report results/paper_table2                                   # Table II, RR(t)/CR(t), DP plots
#
# With a vision-language model configured (vlm.model, and its key in the environment variable named by
# vlm.api_key_env), add the VLM methods on the command line, e.g.
#   codrive sweep scenarios/sweeps/paper_table2.yaml --methods distance_first,idle_first,fcfs,mixed_first,optimal,vlm,codrivevlm \
#     --set vlm.model=openai/gpt-4o
# (`vlm`: VLM dispatch only; `codrivevlm`: VLM dispatch + VLM collision-risk subgraphs + few-shot memory), or
# uncomment them below. The paper ran on CARLA's Town10HD: add --set map=Town10HD.xodr (CARLA's OpenDRIVE file), e.g.
#   codrive sweep scenarios/sweeps/paper_table2.yaml --seeds 3 -j 2 --set output.record=false \
#     --set map=Town10HD.xodr --out results/paper_table2_town10hd
#
# Every method sees the same distance matrix: Euclidean, the paper's (`optimal` would otherwise match on road
# distance, a different problem). Compare on road distance with --grid dispatcher.distance=euclidean,road.
name: paper_table2
base:
  - ../paper/10x30.yaml
  - ../paper/15x30.yaml
  - ../paper/15x40.yaml
  - ../paper/20x40.yaml
  - ../paper/25x40.yaml
methods:
  - distance_first
  - idle_first
  - fcfs
  - mixed_first
  - optimal
  # - vlm
  # - codrivevlm
seeds: 5
distance: euclidean
out: results/paper_table2
