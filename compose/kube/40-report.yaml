---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-report"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "report"
spec:
  backoffLimit: 1
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "report"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: "report"
          image: "zswarm-report:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "zswarm"
            - "report"
            - "/runs/kube100"
            - "--wait"
            - "3600"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
          volumeMounts:
            - name: "runs"
              mountPath: "/runs"
          resources:
            requests:
              cpu: "250m"
              memory: "256Mi"
            limits:
              memory: "1Gi"
      volumes:
        - name: "runs"
          persistentVolumeClaim:
            claimName: "zswarm-runs"
