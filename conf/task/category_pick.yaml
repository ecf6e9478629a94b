name: category_pick
env_id: FetchCategoryPick-v0
