"""The BEV detector (paper sec. 3.1, 3.3): six camera images -> BEV features -> DETR-style 3D boxes."""
