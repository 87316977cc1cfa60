"""Studies: a grid of scene runs over repeated packings, stored, resumed, analysed, drawn."""
