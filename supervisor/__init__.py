"""The supervisor process and its pure priority logic (thesis sec. 4.3.4)."""
