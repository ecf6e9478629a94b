name: auxdistill
