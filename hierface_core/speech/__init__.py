"""Speech (paper sections 2 and 4.3): resampling, 12 mel-cepstral coefficients per video frame
from 40 ms Hamming windows, speaker normalisation, and the speech PCA (eqs 4-5).
"""
