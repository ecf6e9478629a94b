mode: depth
