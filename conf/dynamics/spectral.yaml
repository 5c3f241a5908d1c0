continuity: spectral
