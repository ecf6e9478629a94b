# @package _global_
# Table 3's monolithic baseline, with its defaults from conf/method/monolithic.yaml.
defaults:
  - override /method: monolithic
