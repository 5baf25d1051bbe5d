"""The audio features of section 3.3: reading a channel, the 40-band log filterbank, and the feature cache."""
