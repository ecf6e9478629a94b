# Table 2 aux set without pick_from_fridge (fridge-only distribution).
name: fridge_no_pick_from_fridge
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
