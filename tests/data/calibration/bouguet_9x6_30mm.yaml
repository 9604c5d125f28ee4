# Board of Bouguet's "fifth calibration example" (../shared/data/chessboard/bouguet/README.txt):
# 9 x 6 inner corners (10 x 7 squares), 30 mm squares; no MOCAP markers.
board_id: bouguet-9x6-30mm
pattern: {cols: 9, rows: 6}
square_mm: 30.0
border_mm: 15.0
markers: []
