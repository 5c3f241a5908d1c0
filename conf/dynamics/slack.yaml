continuity: slack
