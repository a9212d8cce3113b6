# Dataset card of the synthetic ICU dataset (made by scripts/make_synthetic_dataset.py;
# the format is described in docs/own_data.md). Paths are relative to this file.
name: synthetic
files:
  observations: observations.csv.gz   # stay_id,minute,item,value (gzipped CSV)
  outcomes: outcomes.csv              # stay_id,death,long_stay (an empty cell = no label)
  statics: statics.csv                # stay_id,age,sex (enter at time 0)
columns:
  id: stay_id
  time: minute
  variable: item
  value: value
time_unit: minutes
window_hours: 48
resolution_minutes: 60
# The problem: two binary tasks; the folds are stratified by the first.
labels: [death, long_stay]
variables:
  - {name: HR, range: [0, 300]}
  - {name: MAP, range: [0, 300]}
  - {name: RespRate, range: [0, 100]}
  - {name: Temp, range: [25, 45]}
  - {name: Lactate, range: [0, 40]}
  - {name: Creatinine, range: [0, 40]}
  - {name: age, range: [0, 120], static: true}
  - {name: sex, range: [0, 1], static: true}
