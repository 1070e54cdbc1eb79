"""Physical systems of the case studies, as dcoc Problems. Physics only: no solver code here."""
