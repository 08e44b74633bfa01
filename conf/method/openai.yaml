# @package _global_
# The full method with a real VLM critic over an OpenAI-compatible server, in the ground-truth twin.
# Runs only when a server is configured: $PWTF_VLM_BASE_URL (the suite passes it on as
# plan.critic.openai.base_url) or plan.critic.openai.base_url; otherwise the suite records
# "not run". Model: plan.critic.openai.model (default gpt-4o; $PWTF_VLM_MODEL overrides it).
plan:
  method: openai
  twin: ground_truth
  critic:
    backend: openai
