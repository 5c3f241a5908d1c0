continuity: jacobian
