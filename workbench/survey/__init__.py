"""Survey tools on top of the maths: multi-station registration (`registration`) and the σ(ρ)
calibration from a static recording (`calibrate`)."""
