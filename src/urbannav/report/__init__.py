"""Tables, figures and the report of the paper's reproduction, from saved results."""
