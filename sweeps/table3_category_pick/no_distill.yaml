# @package _global_
# Table 3's no_distill baseline, with its defaults from conf/method/no_distill.yaml.
defaults:
  - override /method: no_distill
