"""VLM agents: the dispatcher (`vlm`) and the collision-risk grouping, through litellm.

Importing this package does not import litellm; it loads on the first model call.
"""
