# Table 2 aux set without open_fridge (fridge-only distribution).
name: fridge_no_open_fridge
tasks:
  - name: pick
    env_id: FetchPick-v0
    relevant_when: {receptacle: [open], picked: [false], opened: [true]}
  - name: place
    env_id: FetchPlace-v0
    relevant_when: {picked: [true]}
  - name: pick_from_fridge
    env_id: FetchPickFromFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [true]}
