"""The simulated demonstrator: plans, profiles (expert / novice population) and the hand."""
