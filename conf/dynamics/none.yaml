continuity: none
