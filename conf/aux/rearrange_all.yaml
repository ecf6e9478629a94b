# The five aux tasks of the main experiment with the paper's relevance table (tab:aux-skills),
# read literally, as the paper's results were made. Two consequences worth knowing:
# - `picked` is the sticky "did pick object?" of the table: after a drop away from the goal, Place
#   stays the relevant task although the plan needs a re-pick.
# - No aux task covers the pick stage of a cabinet episode (object in the drawer, drawer open, not
#   picked): Pick lists only open receptacles. To distil Pick there too, add `cabinet` to its
#   receptacle list (an ablation, not the paper's table).
name: rearrange_all
tasks:
  - name: pick
    env_id: FetchPick-v0
    relevant_when: {receptacle: [open], picked: [false], opened: [true]}
  - name: place
    env_id: FetchPlace-v0
    relevant_when: {picked: [true]}
  - name: open_fridge
    env_id: FetchOpenFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [false]}
  - name: open_cabinet
    env_id: FetchOpenCabinet-v0
    relevant_when: {receptacle: [cabinet], picked: [false], opened: [false]}
  - name: pick_from_fridge
    env_id: FetchPickFromFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [true]}
