# The paper's policy: ResNet-50 visual encoder, 2-layer LSTM with 512 units.
defaults:
  - policy_schema
visual_encoder: resnet50
visual_base_width: 32
visual_feature_dim: 512
hidden_size: 512
critic_hidden: 512
