/** Resumable uploads (tus) into the store's files/ and the ingest jobs they start. */
export {};
