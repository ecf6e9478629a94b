mode: rgb
