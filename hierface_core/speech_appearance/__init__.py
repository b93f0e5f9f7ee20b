"""The speech-appearance model (paper sections 4.2-4.3): k-means clusters of appearance, a local
linear joint model of scaled appearance and speech per cluster (eqs 6-7), training, the model file.
"""
