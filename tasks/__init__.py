"""ManiSkill3 environments for AuxDistill: the Fetch apartment world, the main task and aux tasks."""
