# The paper's Table III (CoDriveVLM §VI-C): foundation models x {BEV, w/o BEV} on the 20 x 40 setting.
#
# The models are given on the command line (litellm "provider/model" names); each provider's key is read by
# litellm from its usual environment variable (OPENAI_API_KEY, GEMINI_API_KEY, ...):
#   codrive sweep scenarios/sweeps/paper_table3.yaml \
#     --grid vlm.model=openai/gpt-3.5-turbo,openai/gpt-4o-mini,gemini/gemini-1.5-pro,openai/gpt-4o \
#     --max-cost-usd 20 -j 2
#   codrive report results/paper_table3          # -> results/paper_table3/report/table3.{md,tex,csv}
# Every answer is recorded under <run>/answers/; share the results folder and others replay it offline:
#   codrive sweep scenarios/sweeps/paper_table3.yaml --grid vlm.model=... --set vlm.replay=results/paper_table3 \
#     --out results/paper_table3_replay
# The paper's full method adds few-shot memory and VLM subgraphs: --methods codrivevlm (seed a memory first,
# see paper_fewshot.yaml). The paper ran on CARLA's Town10HD: add --set map=Town10HD.xodr (CARLA's OpenDRIVE file).
name: paper_table3
base: ../paper/20x40.yaml
methods:
  - vlm
grid:
  vlm.model: [openai/gpt-4o]
  vlm.image: [true, false]
seeds: 3
set:
  vlm.api_key_env: null       # litellm reads each provider's own variable
  output.record: false
out: results/paper_table3
