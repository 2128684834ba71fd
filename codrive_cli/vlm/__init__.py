"""VLM agents: the dispatcher (`vlm`) and the collision-risk grouping, through litellm; reflection on the
dispatcher's decisions writes corrected items to the memory.

Importing this package does not import litellm; it loads on the first model call.
"""
