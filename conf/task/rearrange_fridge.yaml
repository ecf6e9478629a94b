# Table 2's distribution: "only the Easy episodes and Hard episodes where the object starts in the
# fridge" (every easy kind, the open drawer included, plus the closed fridge).
name: rearrange_fridge
env_id: FetchRearrange-v0
kinds: [plain, open_cabinet, open_fridge, closed_fridge]
# The paper's Tables 2 and 4 report All as the mean of Easy and Hard: equal counts of each.
eval_easy_hard: [1, 1]
