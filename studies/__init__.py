"""studies: the tethernet command line and the studies that compose the other packages."""
