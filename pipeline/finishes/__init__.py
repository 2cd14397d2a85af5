"""Wall finishes (issue 15, part 1): each wall's surface classified per region into painted plaster, ceramic
tiles, wood panelling, glass, concrete or wallpaper, after the semantic-mapping seed (extra-trees on 4 × 4-pixel
HSV windows, fused). `classify.classify_finishes` makes a wall's `record.FinishMap`; `overlay`, `review`,
`cache` and `summary` are what the app, the journal, the project cache and the command line use of it.
"""
