# @package _global_
# The paper's full method: MPC with CEM in the reconstructed twin (data/twin/<scene>), subtasks and
# view choice on, oracle critic (swap in a VLM with `openai`). Select: `+method=full`, or
# `python -m pwtf.score.run_suite --methods full`.
plan:
  method: full
  twin: reconstruction
  critic:
    backend: oracle
