"""ManiSkill3 environments for AuxDistill: the Fetch apartment world, the main task and aux tasks.

Import-light on purpose (tasks.catalog is read during config validation). `import tasks.envs`
registers the env ids with ManiSkill/gymnasium. Map: world/ (FetchHomeEnv: env, scene, robot,
suction grasp, state reads, observations, info), layout.py (procedural apartments), objects.py (20 categories),
episodes.py (episode generator + cache), specs.py (task specs: Rearrange; reward terms),
aux_tasks.py / category_pick.py (aux task specs), observations.py (to_contract_obs), oracle.py
(scripted privileged controller), multitask/ (the batched multi-task env: a CPU worker pool or
one GPU batch), api.py (learner contract).
"""
