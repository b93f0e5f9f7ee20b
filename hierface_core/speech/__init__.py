"""Speech (paper sections 2 and 4.3): resampling, mel-cepstral coefficients per video frame (12, or 13 with c0)
from 40 ms Hamming windows, speaker normalisation, and the speech PCA (eqs 4-5).
"""
