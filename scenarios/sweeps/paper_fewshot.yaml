# The paper's few-shot ablation: CoDriveVLM with K = 0..5 memory items per prompt (the paper found K = 3 best).
#
# It needs a vision-language model (vlm.model, its key in the environment variable named by vlm.api_key_env)
# and a filled memory; build one first, e.g.
#   codrive memory seed scenarios/paper/20x40.yaml --episodes 5 --path memory_db
#   codrive sweep scenarios/sweeps/paper_fewshot.yaml --set vlm.model=openai/gpt-4o -j 2
#   codrive report results/paper_fewshot
# Reflection is off so that every run reads the same memory (parallel runs never write to it).
name: paper_fewshot
base: ../paper/20x40.yaml
methods:
  - codrivevlm
grid:
  memory.k: [0, 1, 2, 3, 4, 5]
seeds: 3
set:
  memory.reflection: false
out: results/paper_fewshot
