# @package _global_
# The embedded default (make run): finishes within 15 minutes on 2 CPU cores.
scale:
  name: cpu
