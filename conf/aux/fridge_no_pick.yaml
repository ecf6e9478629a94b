# Table 2 aux set without pick (fridge-only distribution).
name: fridge_no_pick
tasks:
  - name: open_fridge
    env_id: FetchOpenFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [false]}
  - name: place
    env_id: FetchPlace-v0
    relevant_when: {picked: [true]}
  - name: pick_from_fridge
    env_id: FetchPickFromFridge-v0
    relevant_when: {receptacle: [fridge], picked: [false], opened: [true]}
