# Table 2 aux set (task=rearrange_fridge: every easy episode and the closed fridge). As in
# rearrange_all, no aux task is relevant while picking from the (already open) drawer of an easy
# open-cabinet episode: Pick lists open receptacles only, as the paper's relevance table does.
name: fridge_all
tasks:
  - name: pick
    env_id: FetchPick-v0
    relevant_when: {receptacle: [open], picked: [false], opened: [true]}
  - name: open_fridge
    env_id: FetchOpenFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [false]}
  - name: place
    env_id: FetchPlace-v0
    relevant_when: {picked: [true]}
  - name: pick_from_fridge
    env_id: FetchPickFromFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [true]}
