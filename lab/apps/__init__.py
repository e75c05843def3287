"""Apps: the notebooks' interactive widgets."""
