"""The inference node's core: synchronised RGB-D, instruction and joints -> the policy's next keyframe."""
