# @package _global_
# Table 3's rl_curriculum baseline, with its defaults from conf/method/rl_curriculum.yaml.
defaults:
  - override /method: rl_curriculum
