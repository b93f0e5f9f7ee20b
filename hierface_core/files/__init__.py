"""Inputs and files (paper section 3, data acquisition): the corpus of one speaker (video at 25
frames/s, its audio, 82 landmarks per frame), .pts and landmark JSON, projects, and the
safe-write store every output goes through.
"""
