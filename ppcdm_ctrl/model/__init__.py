"""The rig model: the config schema and its loading (pydantic), overlays, geometry and
rotations. Pure; imported by every layer above and by the simulator; imports nothing of ours."""
