continuity: sampling
