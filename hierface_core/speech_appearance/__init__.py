"""The speech-appearance model (paper section 5): k-means clusters of appearance with a local
linear speech-appearance model each (eqs 6-7), training, and the model file.
"""
