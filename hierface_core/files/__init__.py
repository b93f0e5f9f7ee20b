"""Inputs and files: the corpus (video, audio, landmarks), projects and the safe-write store."""
