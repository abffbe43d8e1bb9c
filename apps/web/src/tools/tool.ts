/** A tool of the tools bar: one is active at a time. */
export interface Tool {
  id: string;
  label: string;
  hint: string;
  /** Extra inputs shown in the bar while the tool is active. */
  options?: HTMLElement;
  start(): void;
  stop(): void;
}
