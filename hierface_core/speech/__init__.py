"""Speech (paper section 4): resampling, 12 mel-cepstral coefficients per video frame,
speaker normalisation and the speech PCA.
"""
