/** Surface categories on typed arrays: ground filter, height above ground, building / vegetation. */
