/**
 * The messages between a WorkerPool and its threads. A request is the task itself with the id of the
 * request added (so a task has no `id` of its own); a reply carries the result, or the error's message
 * (what users see) and, for debugging, its stack.
 */
export type TaskRequest<T> = T & { id: number };
export type TaskReply<R> = { id: number; result: R; error?: undefined } | { id: number; error: string; stack?: string; result?: undefined };
